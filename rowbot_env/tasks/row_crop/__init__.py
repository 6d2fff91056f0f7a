"""The row-crop task (``RowBot/RowCrop-v0``): the field, the route, the weeds and the
nozzle array, the field's realities, their compiled per-step kernels, and the
environments."""
