/*
 * racing_lib book: let the Jupyter widgets HTML manager typeset with MathJax 3.
 *
 * The widget manager of ipywidgets 8 (@jupyter-widgets/html-manager 1.0)
 * typesets widget labels with the MathJax 2 call
 *     MathJax.Hub.Queue(["Typeset", MathJax.Hub, element])
 * whenever window.MathJax exists. MathJax 3 has no Hub, so on a page with both
 * math and widgets that call throws ("Cannot read properties of undefined
 * (reading 'Queue')") and the label's TeX stays as it is. This file adds a
 * minimal Hub.Queue that hands such jobs to MathJax 3's typesetPromise.
 *
 * Copied to vendor/ by scripts/book_assets.py; book/_config.yml loads it
 * (nb_ipywidgets_js) before RequireJS and the widget manager, and so before
 * they render the widgets.
 */
(function () {
  "use strict";

  function typeset(mathjax, element) {
    var ready = mathjax.startup && mathjax.startup.promise
      ? mathjax.startup.promise
      : Promise.resolve();
    ready
      .then(function () {
        return mathjax.typesetPromise ? mathjax.typesetPromise([element]) : null;
      })
      .catch(function (err) {
        console.warn("MathJax could not typeset a widget", err);
      });
  }

  function install() {
    var mathjax = window.MathJax;
    if (!mathjax || mathjax.Hub || String(mathjax.version || "").charAt(0) !== "3") {
      return;
    }
    mathjax.Hub = {
      Queue: function () {
        for (var i = 0; i < arguments.length; i++) {
          var job = arguments[i];
          if (Array.isArray(job) && job[0] === "Typeset" && job[2]) {
            typeset(mathjax, job[2]);
          }
        }
      },
    };
  }

  // MathJax is loaded with "defer": it has run by DOMContentLoaded, and this
  // listener is registered before the widget manager's.
  if (document.readyState === "loading") {
    document.addEventListener("DOMContentLoaded", install);
  } else {
    install();
  }
})();
