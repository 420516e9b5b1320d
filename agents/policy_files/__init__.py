"""Policy files on disk ↔ policy objects without unpickling: the ``model.zip`` archive, its
spaces and keyword arguments, the class allow-list, ``policy.json`` and the shipped policies."""
