"""The wireframe as data: its curves, how they meet (the graph), where their ends go."""
