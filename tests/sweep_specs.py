"""Small design-space sweep specs for the tests (each 200 configurations of short runs)."""

from __future__ import annotations

from pathlib import Path

# Parameter grid axes outside, an initial-state grid inside: groups of 25 robots that share their kernel
# parameters (run_batch's blocks); chunks of 30 cut groups into pieces of 25 and 5 (5 runs robot by robot).
GRID = """
scenario = "parallel-parking"
set = { duration = 0.5 }
chunk = 30
band = [0.05, 0.05]

[axes]
sigma = { grid = [-0.5, -0.1, 4] }
kappa = { values = [3, 6] }
initial.theta = { grid = [-0.3, 0.3, 25] }
"""

# Random samples of parameters and of the initial state (every configuration its own parameters: one robot
# per group), crossed with choice and bound axes, including the saturation-aware layer.
RANDOM = """
{
  "scenario": "switching",
  "set": {"duration": 0.5},
  "samples": 50,
  "seed": 7,
  "chunk": 16,
  "metrics": ["settling_time", "peak_theta", "peak_u1", "peak_u2", "peak_tau1", "effort",
              "final_position_error", "final_heading_error", "time_at_bound", "t_end", "steps", "last_outside"],
  "axes": {
    "saturation": {"values": ["clip", "aware"]},
    "u_max": {"values": [8, 30]},
    "sigma": {"random": [-0.5, -0.1]},
    "m_b": {"random_log": [5, 40]},
    "initial.theta": {"random": [-0.3, 0.3]}
  }
}
"""


def write(folder: Path, name: str, text: str) -> Path:
    path = folder / name
    path.write_text(text)
    return path
