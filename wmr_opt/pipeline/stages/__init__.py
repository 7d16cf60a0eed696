"""The pipeline's stages: each module's ``run(ctx)`` computes one stage into its folder."""
