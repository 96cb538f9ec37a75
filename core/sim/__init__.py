"""collabslam.sim: scenario, Stage import, world, sensors, detection, the simulation loop."""
