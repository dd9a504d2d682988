"""The paper reproduction: analysis of trajectories and tables (:mod:`.analysis`), one module
per figure (:mod:`.figures`), the claims report (:mod:`.report`) and the job that computes,
saves and draws it all (:mod:`.reproduce`)."""
