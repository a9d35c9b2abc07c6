"""Multi-Head ResNet-18 policy learning and offline evaluation (issue: policy learning)."""
