site_name: trajscale
site_description: Online trajectory scaling for robot manipulators
docs_dir: docs
strict: true

theme:
  name: material
  font: false  # the system's fonts: no request to Google Fonts
  features:
    - navigation.sections
    - content.code.copy
  palette:
    primary: indigo

# The config reference (config-reference.md) is generated at build time from
# trajscale/config.py's models.
hooks:
  - tools/config_reference.py

plugins:
  # offline: the built site works from file:// (no search server, no CDN)
  - offline
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: false
            members_order: source
            filters: ["!^_"]
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            docstring_options:
              warn_missing_types: false

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences

validation:
  links:
    anchors: warn

nav:
  - Home: index.md
  - Getting started:
      - Install and the kernels: install.md
      - Running configs: usage.md
  - Guides:
      - Configs: configs.md
      - Config reference: config-reference.md
      - Robots: robots.md
      - Paths and time-laws: paths.md
      - The filter alone: filter.md
      - Online use and robot clients: online.md
      - Sweeps: sweeps.md
      - The third order: third-order.md
  - Results:
      - The paper reproduced: paper.md
      - Reliability: reliability.md
      - Speed: speed.md
  - Architecture: architecture.md
  - API reference: api.md
