site_name: jaxrot
site_description: "Differentiable 3D rotations for JAX: trustworthy conventions, NaN-free gradients, fast under jit and vmap."
docs_dir: docs
exclude_docs: |
  hooks/

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - toc.follow
  palette:
    - scheme: default
      primary: indigo
      toggle:
        icon: material/weather-night
        name: Dark mode
    - scheme: slate
      primary: indigo
      toggle:
        icon: material/weather-sunny
        name: Light mode

hooks:
  - docs/hooks/api_reference.py

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.arithmatex:
      generic: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details
  - pymdownx.snippets:
      base_path: ["."]
      check_paths: false

extra_javascript:
  - javascripts/mathjax.js
  - https://unpkg.com/mathjax@3/es5/tex-mml-chtml.js

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: null  # jaxrot's docstrings are plain markdown
            show_root_heading: true
            show_root_full_path: false
            show_source: false
            show_signature_annotations: true
            separate_signature: true
            signature_crossrefs: false
            heading_level: 3
            members_order: source

nav:
  - Getting started: index.md
  - Conventions: conventions.md
  - Representations:
      - Linear algebra and SO(2): linalg.md
      - Elementary rotations and Euler angles: euler.md
      - Axis-angle and rotation vectors: axis_angle.md
      - Quaternions: quaternions.md
      - Rotation groups and symmetry: groups.md
      - MRPs, Davenport angles, shortest arc: mrp_davenport.md
  - Rotation objects (SciPy's interface): rotation.md
  - Rigid transforms and SE(3): rigid_transform.md
  - "Lie groups: SO(2), SE(2), SO(3), SE(3), Sim(3)": lie.md
  - Optimising over rotations (jaxrot.manifold): manifold.md
  - Coming from SciPy: scipy.md
  - Choosing a parameterisation: choosing.md
  - Gradients and gimbal lock: gradients.md
  - Fitting: fitting.md
  - Convention detective: detective.md
  - Command line: cli.md
  - Interop: interop.md
  - Benchmarks: benchmarks.md
  - Scaling across devices: scaling.md
  - Architecture: architecture.md
  - API reference: api.md
