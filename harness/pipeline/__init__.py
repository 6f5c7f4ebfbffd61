"""The control loop: one pipeline of five stages (sample, check, estimate, control, advance)."""
