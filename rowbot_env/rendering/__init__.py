"""Drawing the environments' frames (``render_mode="rgb_array"``)."""
