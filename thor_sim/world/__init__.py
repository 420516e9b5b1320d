"""The warehouse world: layout, pymunk replay, rendering."""
