# Table of contents of the racing_lib book (Jupyter Book 1, sphinx-external-toc).
# The chapters are the notebooks in notebooks/ at the repository root; the
# committed symlink book/notebooks -> ../notebooks puts them inside the book
# folder, where Jupyter Book needs its sources. tests/test_packaging.py checks
# that every file named here exists.
format: jb-book
root: intro
parts:
  - caption: Models
    chapters:
      - file: notebooks/01_vehicle_model
      - file: notebooks/02_pacejka_load_sensitivity
      - file: notebooks/03_drafting
  - caption: Planning
    chapters:
      - file: notebooks/04_raceline
      - file: notebooks/05_cost_terms
      - file: notebooks/06_overtaking
      - file: notebooks/07_drafting_in_traffic
      - file: notebooks/08_the_race
      - file: notebooks/09_real_time
  - caption: Reproduction
    chapters:
      - file: notebooks/10_reproducibility
      - file: notebooks/11_scenario_sweeps
  - caption: Notes
    chapters:
      - file: errata
      - file: negative_results
      - file: references
