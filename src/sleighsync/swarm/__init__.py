"""N sleighs as a swarm: collective measures of a run (:mod:`.collective`)."""

from .collective import Collective, collective, heading_clusters, of_row, pair_relation

__all__ = ["Collective", "collective", "heading_clusters", "of_row", "pair_relation"]
