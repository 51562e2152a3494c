"""Offline pipeline that makes the G&CNets: OCP, datasets, training, export, evaluation."""
