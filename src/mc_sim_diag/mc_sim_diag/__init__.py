"""mc-sim diagnosis: signal analysis of recorded runs (pure numpy, no rclpy)."""
