"""Process-wide settings made before the heavy imports: the CPU thread pool (`cpu_threads`) and MuJoCo's OpenGL
backend (`gl_backend`). The host side of a training run is `mnse_jax.runner`."""
