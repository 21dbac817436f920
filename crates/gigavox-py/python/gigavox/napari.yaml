# The npe2 manifest of gigavox's napari plugin (entry point `napari.manifest` in pyproject.toml).
# The sample_data list is gigavox.SCENES, one command each (tests/test_napari.py checks they agree).
name: gigavox
display_name: gigavox
schema_version: 0.2.0
contributions:
  commands:
    - id: gigavox.get_reader
      title: Open with gigavox
      python_name: gigavox.napari._reader:napari_get_reader
    - id: gigavox.render_widget
      title: Render the 3D view with gigavox
      python_name: gigavox.napari._widget:RenderWidget
    - id: gigavox.sample_sponge
      title: Menger sponge
      python_name: gigavox.napari._sample:sponge
    - id: gigavox.sample_fractal
      title: Fractal
      python_name: gigavox.napari._sample:fractal
    - id: gigavox.sample_noise
      title: Noise
      python_name: gigavox.napari._sample:noise
    - id: gigavox.sample_sphere
      title: Sphere
      python_name: gigavox.napari._sample:sphere
    - id: gigavox.sample_torus
      title: Torus
      python_name: gigavox.napari._sample:torus
  readers:
    - command: gigavox.get_reader
      # Folders are offered to every reader that accepts directories; gigavox takes those holding zarr.json.
      filename_patterns: ["*.zarr", "*.vdb", "*.raw", "*.raw.zst", "*.json"]
      accepts_directories: true
  widgets:
    - command: gigavox.render_widget
      display_name: Render with gigavox
  sample_data:
    - key: sponge
      display_name: Menger sponge (gigavox scene)
      command: gigavox.sample_sponge
    - key: fractal
      display_name: Fractal (gigavox scene)
      command: gigavox.sample_fractal
    - key: noise
      display_name: Noise (gigavox scene)
      command: gigavox.sample_noise
    - key: sphere
      display_name: Sphere (gigavox scene)
      command: gigavox.sample_sphere
    - key: torus
      display_name: Torus (gigavox scene)
      command: gigavox.sample_torus
