# The reference as a site: `make docs` builds it into site/, `make test` builds it too, and
# either fails on any warning (--strict): a link to a page, anchor or image that is not there,
# a page left out of the nav, a docstring the API pages cannot render. It builds offline: no
# web fonts, no plugin that fetches anything.
site_name: corral
site_description: A quadrotor swarm flown to consensus over Eclipse Zenoh, with MuJoCo physics and a browser dashboard.
docs_dir: docs
site_dir: site
strict: true

# The hooks fill the pages that are pointers in docs/ (docs/hooks.py): the home page with
# README.md, the command-line reference with what the parser itself renders, the scenario
# format and the vehicle model with their READMEs beside the code; and they map links to
# those files to their pages.
hooks:
  - docs/hooks.py

exclude_docs: |
  *.py
  __pycache__/
  figures/figures.json

theme:
  name: material
  font: false  # Material's default is Google Fonts, fetched from the web: the system's fonts instead
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.highlight
  palette:
    - scheme: default
      toggle: {icon: material/brightness-7, name: Dark mode}
    - scheme: slate
      toggle: {icon: material/brightness-4, name: Light mode}

markdown_extensions:
  - admonition
  - attr_list
  - md_in_html
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.details

plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            extensions: [docs/griffe_roles.py]  # :func:`x` as `x`
            docstring_style: sphinx
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            show_signature_annotations: true
            separate_signature: true
            merge_init_into_class: true
            filters: ["!^_"]

# Every link is checked; with strict: true a warning is an error.
validation:
  nav:
    omitted_files: warn
    not_found: warn
    absolute_links: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

nav:
  - Home: index.md
  - Using corral:
      - Commands: commands.md
      - Scenario files: scenarios.md
      - Fault injection: faults.md
      - Fly your own law: laws.md
      - Several machines and containers: machines.md
      - Secure mode: security.md
      - Foxglove: foxglove.md
      - ROS 2: ros2.md
  - Reference:
      - Command line: reference/cli.md
      - The wire and validation: wire.md
      - Time and the lockstep rule: time.md
      - Python API:
          - api/index.md
          - The scenario loader: api/scenario.md
          - The law: api/law.md
          - Laws: api/laws.md
          - corral check's analysis: api/check.md
          - The summary: api/summary.md
  - How it works:
      - Design: design.md
      - Theory and deviations: theory.md
      - The vehicle model: vehicle.md
      - Performance: performance.md
      - Testing: testing.md
