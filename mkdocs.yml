site_name: hinfwalk
site_description: Robust H-infinity state-feedback design for walking robots and other mechanical systems in contact
docs_dir: docs
site_dir: site
strict: true

theme:
  name: material
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.details
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.inlinehilite

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [src]
          options:
            docstring_style: numpy
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            filters: ["!^_"]
            merge_init_into_class: true
            separate_signature: true
            show_signature_annotations: true

# Build-time pages: the claims table from the latest report, the availability of the
# features that the tutorials describe (read from the installed CLI).
hooks:
  - tools/docs_hooks.py

validation:
  links:
    not_found: warn
    anchors: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - The flat quadruped of the paper: tutorials/flat-quadruped.md
      - A robot from its URDF: tutorials/urdf-robot.md
      - Gain and torque bounds: tutorials/bounds.md
      - python-control in and out: tutorials/python-control.md
      - Sampled-data design: tutorials/sampled-data.md
      - Gain schedules and Dask: tutorials/schedules.md
      - "Walking: gait, periodic gains, MuJoCo": tutorials/walking.md
  - Claims of the paper: claims.md
  - Architecture: architecture.md
  - Derivations:
      - The constrained linear model: model.md
      - Design, LMIs and bounds: design.md
      - The design SDPs and the native solver: solver.md
      - Sampled-data design: sampled.md
      - The observer-based baseline: observer.md
      - Analysis: analysis.md
      - Simulation: simulation.md
      - URDF robots: urdf.md
      - Gain schedules and Dask: schedule.md
      - "Walking: gaits and periodic gains": walking.md
      - Experiments and report: experiments.md
      - Tests and their independent routes: testing.md
  - API reference:
      - Overview: reference/index.md
      - hinfwalk.lti: reference/lti.md
      - hinfwalk.model: reference/model.md
      - hinfwalk.design: reference/design.md
      - hinfwalk.analysis: reference/analysis.md
      - hinfwalk.simulate: reference/simulate.md
      - hinfwalk.experiments: reference/experiments.md
      - hinfwalk.schedule, hinfwalk.distributed: reference/schedule.md
      - hinfwalk.gait, periodic design: reference/gait.md
      - hinfwalk.interop: reference/interop.md
      - Errors: reference/errors.md
