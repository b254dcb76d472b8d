"""Validation: deviation δ from the plan, disturbance estimates against α·D, and the verdict."""
