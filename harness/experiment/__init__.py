"""One experiment: its spec, the modules under test, the sensors' calibration from the scenario, and the pipeline that renders, senses and scores."""
