"""Maths and types shared by every layer: rotations, rigid transforms, the camera model."""
