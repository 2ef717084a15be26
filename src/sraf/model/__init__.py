"""What a team plans over: threat maps, formations and their layers, the pose lattice, the move models."""
