"""The paper job (``craneval paper``): the plan, the statistics and the run."""
