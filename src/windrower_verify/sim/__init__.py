"""The reference cascade implementation (controller as the embedded modules run it + plant)."""
