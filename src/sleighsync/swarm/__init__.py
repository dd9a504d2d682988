"""N sleighs as a swarm: collective measures of a run (:mod:`.collective`), named patterns of
phases and headings and the platform's scaling with N (:mod:`.patterns`)."""

from .collective import Collective, heading_clusters, measure, of_row, pair_relation
from .patterns import heading_pattern, phase_pattern, scaled_platform

__all__ = ["Collective", "heading_clusters", "heading_pattern", "measure", "of_row",
           "pair_relation", "phase_pattern", "scaled_platform"]
