"""The figure-eight task (``RowBot/FigureEight-v0``)."""
