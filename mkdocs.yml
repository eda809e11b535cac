site_name: offroad-sim
site_description: A closed-loop, headless MuJoCo test bed for camera-based off-road navigation and phantom braking
docs_dir: docs
theme:
  name: material
  features:
    - navigation.sections
    - content.code.copy
plugins:
  - search
  - mkdocstrings:
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            heading_level: 3
            show_source: false
            members_order: source
markdown_extensions:
  - admonition
  - tables
  - toc:
      permalink: true
  - pymdownx.highlight
  - pymdownx.superfences
  - pymdownx.snippets:
      # docs/changelog.md includes CHANGELOG.md from the repository root
      base_path: [.]
      check_paths: true
validation:
  anchors: warn
# Campaign reports and study outputs are linked from the pages, not listed in the nav.
not_in_nav: |
  /campaign_*/
  /study_*/
nav:
  - Home: index.md
  - Getting started: getting-started.md
  - Concepts: concepts.md
  - The Gymnasium env: env.md
  - Perception:
      - Models, data, training: perception.md
      - Evaluate your segmenter: evaluate_your_segmenter.md
      - Perception sources: perception_sources.md
      - The papers' studies: studies.md
  - Sensing: sensing.md
  - The default stack: default-stack.md
  - Learned driving: learned-driving.md
  - Braking suite: braking-suite.md
  - Campaigns and reports: campaigns.md
  - Performance: performance.md
  - Code layout: layout.md
  - Reproducing shipped results: reproducing.md
  - API reference: api.md
  - Changelog: changelog.md
