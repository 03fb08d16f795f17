"""The reduced-order pendulum (Padé, exact delay, sampled data), its link to the simulated leg, and the paper's claims."""
