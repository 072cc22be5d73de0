"""The run on a wireframe and on a file: options, state, stages, finish, cases."""
