site_name: STON route service
site_description: Shortest homotopic paths, smooth paths, convex hulls and planning among obstacles, as a GeoJSON service
docs_dir: docs
site_dir: site
strict: true
theme:
  name: material
  font: false          # no fonts from outside: the site loads only its own files
  features:
    - navigation.sections
    - content.code.copy
hooks:
  - scripts/docs_hooks.py
markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
validation:
  omitted_files: warn
  absolute_links: warn
  unrecognized_links: warn
  anchors: warn
nav:
  - Home: index.md
  - Guides:
      - Requests: guides/requests.md
      - Obstacle layers: guides/layers.md
      - OGC API: guides/ogc.md
      - Planning: guides/planning.md
      - Batches: guides/batches.md
      - The map page and the CLI: guides/page-and-cli.md
  - Deploying: deploy.md
  - Reliability: reliability.md
  - The engine: engine.md
  - API reference: reference/api.md
  - Benchmarks: benchmarks.md
  - Changelog: changelog.md
