"""Scripted expert demonstrations and the dataset factory (issue: expert demonstrations)."""
