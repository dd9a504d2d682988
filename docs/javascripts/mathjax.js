// MathJax 3's configuration, read by assets/mathjax/tex-chtml.js, which loads after this file
// (docs/hooks/mathjax.py copies MathJax into the site). TeX is looked for only inside
// arithmatex's elements (\( \) and \[ \]) and the notebooks' markdown cells ($ $ and $$ $$):
// the page's container is ignored and those two classes opt back in (with their children),
// so a "$" elsewhere, e.g. in "$ sleighsync ..." or "$HOME", is never taken for maths.
window.MathJax = {
  tex: {
    inlineMath: [["\\(", "\\)"], ["$", "$"]],
    displayMath: [["\\[", "\\]"], ["$$", "$$"]],
    processEscapes: true,
    processEnvironments: true,
  },
  options: {
    ignoreHtmlClass: "md-container",
    processHtmlClass: "arithmatex|jp-MarkdownOutput",
    enableMenu: false,  // its choices load components (other renderers, speech) not shipped
  },
};
