site_name: torchrl_novelty
site_description: Autoencoder novelty detection as an intrinsic reward, for TorchRL (Kubovčik et al., Sensors 2023)
strict: true
docs_dir: docs
exclude_docs: hooks/   # the API reference's Griffe extension, not a page
theme:
  name: mkdocs
nav:
  - Overview: index.md
  - The library: library.md
  - "The app: run dir, interruption, resume": run_dir.md
  - Sweeps and launchers: sweeps.md
  - Performance: performance.md
  - Results: results.md
  - SAC and a robotics maze: sac.md
  - API reference: api.md
markdown_extensions:
  - toc:
      permalink: true
  - tables
  - fenced_code
plugins:
  - search
  - mkdocstrings:
      default_handler: python
      handlers:
        python:
          paths: [.]
          options:
            docstring_style: google
            show_source: false
            show_root_heading: true
            members_order: source
            filters: ["!^_"]
            extensions: [docs/hooks/sphinx_roles.py]   # Sphinx roles in the docstrings read as code
validation:
  links:
    # the pages link to result files outside docs/ (../benchmarks/results/...), which the site does
    # not hold; tests/test_docs.py checks that every relative link names an existing file
    not_found: info
    anchors: warn
    absolute_links: info
    unrecognized_links: warn
