"""The multibody model of a subject: scaling (eq 3.1), ranges of motion, the NeckModel, kinematics and inverse dynamics."""
