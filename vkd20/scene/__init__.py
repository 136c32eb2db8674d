"""The scene: its keys and their checks, the camera, the world as the GPU sees it, framing and motion."""
