"""What every node of the stack shares; it imports neither the world nor the learning."""
