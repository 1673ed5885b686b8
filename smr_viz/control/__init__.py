"""Controllers: CL balance (eqs. 15, 18, 19), SE(2) posture (eqs. 21-22, 28), bounded inputs."""
