"""Torch modules of the learning stack (imported only by the training and inference code)."""
