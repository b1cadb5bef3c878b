"""Pipelines: multi-stage jobs (collect, train, evaluate) that resume stage by stage."""
