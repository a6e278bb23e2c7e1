"""Constants shared by the pipeline tests."""

# Tiny views and predictions: the pipeline's machinery at a fraction of the cost.
TINY = ["--preset", "fast", "--set", "render.width_px=128", "--set", "render.height_px=96",
        "--set", "predictor.simulated.process_width_px=84", "--set", "predictor.simulated.process_height_px=56"]
