"""A protocol-level fake UR controller: RTDE, primary/secondary/real-time, dashboard, URScript."""
