"""Deploying the controller: C99 sources of the sampled controller and of the model (issue 10)."""
