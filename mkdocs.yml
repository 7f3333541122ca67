site_name: pin-dem
site_description: >-
  Free-floating space manipulators in contact: Dynamically Equivalent Manipulator models on
  Pinocchio and adaptive neural-network H-infinity force/position control.
docs_dir: docs
site_dir: site
strict: true
# docs/design.md: notes for contributors; docs/hooks.py: the build's hook (neither is a page)
exclude_docs: |
  design.md
  hooks.py

theme:
  name: material
  font: false          # no web fonts: the site builds and reads offline
  features:
    - navigation.sections
    - navigation.top
    - content.code.copy
    - search.suggest
  palette:
    - scheme: default
      primary: indigo

validation:
  nav:
    omitted_files: warn
    not_found: warn
  links:
    not_found: warn
    anchors: warn
    absolute_links: warn
    unrecognized_links: warn

markdown_extensions:
  - admonition
  - attr_list
  - tables
  - toc:
      permalink: true
  - pymdownx.superfences
  - pymdownx.highlight
  - pymdownx.details

hooks:
  - docs/hooks.py

plugins:
  - search
  - mkdocs-jupyter:
      # the notebooks are committed without outputs; they are executed into their pages
      # (quick mode unless PIN_DEM_QUICK is set; PIN_DEM_DOCS_EXECUTE=false skips that)
      execute: !ENV [PIN_DEM_DOCS_EXECUTE, true]
      allow_errors: false
      cache: false       # outputs always from the code as it is
      include_source: true
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            show_root_full_path: true
            members_order: source
            heading_level: 2
            show_signature_annotations: true
            separate_signature: true
            filters: ["!^_"]
            merge_init_into_class: true

nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Tutorials:
      - Dynamics queries: tutorials/dynamics-queries.md
      - Bring your own robot: tutorials/bring-your-own-robot.md
      - The controller: tutorials/the-controller.md
      - Pressing on a surface: tutorials/pressing-on-a-surface.md
      - Campaigns: tutorials/campaigns.md
      - An arm on a spacecraft: tutorials/arm-on-a-spacecraft.md
      - "Notebook: dynamics queries": notebooks/01_dynamics_queries.ipynb
      - "Notebook: controller tuning": notebooks/02_controller_tuning.ipynb
      - "Notebook: reproduce the paper": notebooks/03_reproduce_paper.ipynb
  - How-to:
      - Write a scenario: how-to/write-a-scenario.md
      - Mount an arm on a spacecraft: how-to/mount-an-arm.md
      - Arms with six and seven joints: how-to/six-and-seven-joints.md
      - Run on a cluster: how-to/run-on-a-cluster.md
      - Run the compiled path: how-to/compiled.md
      - Tune the gains: how-to/tune.md
      - Play a run back: how-to/playback.md
  - Reference:
      - Command line: reference/cli.md
      - Scenario keys: reference/scenario-keys.md
      - Output files: reference/outputs.md
      - Robots: reference/robots.md
      - Conventions: reference/conventions.md
      - API:
          - pin_dem (models): reference/api/pin_dem.md
          - pin_dem.control: reference/api/control.md
          - pin_dem.sim: reference/api/sim.md
  - Explanation:
      - The DEM: explanation/dem.md
      - The reduction: explanation/reduction.md
      - The law and its variants: explanation/law.md
      - The contact controller: explanation/contact-controller.md
      - The MuJoCo contact: explanation/mujoco-contact.md
      - Choices where the paper is silent: explanation/choices.md
      - Verdicts and tolerances: explanation/verdicts.md
  - Results:
      - How to read them: results/index.md
      - The paper's cases: results/paper.md
      - Studies: results/studies.md
      - Contact controller: results/contact.md
      - Three plants: results/mujoco.md
      - Campaigns: results/campaigns.md
      - A campaign that separates the controllers: results/campaign-wide.md
      - Speed: results/speed.md
      - "Speed: one compiled function per structure": results/speed-compiled.md
      - "Speed: building a setup": results/speed-setup.md
