"""The thin Blender layer: animation I/O, properties, operators, panels, ghosts, rendering."""
