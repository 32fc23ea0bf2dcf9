"""The paper's experiment in simulation: virtual humans, trials and the batch study."""
