"""Thin click sub-commands of ``wmr-opt``; each module holds one job's command."""
