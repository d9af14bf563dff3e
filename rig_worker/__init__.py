"""RoadLab rig worker: real-time execution of runs on a simulated or real rig."""
