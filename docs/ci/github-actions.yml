# Headless rendering checks of mrfetch previews on GitHub Actions: no GPU, no display.
#
# Copy this file to .github/workflows/render-checks.yml in the repository that holds your
# datasets, your manifest and its reference images (docs/ci.md), and set MANIFEST.
# mrfetch exits 0 when every check passes, 1 on a mismatch, 2 on bad input; a failed run
# uploads the renders and their diff images as the artifact "render-check".
name: render-checks

on: [push, pull_request]

jobs:
  render-checks:
    runs-on: ubuntu-24.04
    env:
      MANIFEST: renders.toml  # your manifest, relative to the repository root
      MRFETCH: mrfetch        # what pip installs: a version from your index, a wheel, or git+https://...
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      # Mesa's software EGL (llvmpipe) for entries with renderer = "egl"; the TinyRenderer,
      # the default, needs none of it.
      - name: Mesa EGL
        run: sudo apt-get update && sudo apt-get install -y --no-install-recommends libegl1 libegl-mesa0 libgl1 libgl1-mesa-dri
      - name: Install mrfetch
        run: python -m pip install "$MRFETCH"
      - name: Render checks
        run: mrfetch render --check "$MANIFEST" --out render-check
      - name: Keep the renders and diff images of a failed run
        if: failure()
        uses: actions/upload-artifact@v4
        with:
          name: render-check
          path: render-check/
