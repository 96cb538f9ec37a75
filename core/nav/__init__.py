"""collabslam.nav: costmap, A*, frontiers, waypoint follower, local explorer, Algorithm 3."""
