"""The crane hall as data: validated scenarios and the builders that turn them into Mitsuba dicts.

Nothing in here imports Mitsuba; textures are numpy arrays that the renderer converts.
"""
