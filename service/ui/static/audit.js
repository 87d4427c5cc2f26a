// FDT Navigator audit page: a little plain JavaScript; every page also works without it.
(function () {
  "use strict";
  document.documentElement.classList.add("js");
  document.addEventListener("DOMContentLoaded", function () {
    // Switch knowledge base as soon as one is picked.
    document.querySelectorAll("select[data-autosubmit]").forEach(function (select) {
      select.addEventListener("change", function () { select.form.submit(); });
    });
    // Filter a list (the rules) by what is typed: comma-separated phrases, each matched whole
    // ("D0 is SC" is not "D0 is not SC"), all of them; spaces and case do not count.
    // data-filter-empty names what says "none".
    var squeeze = function (text) { return text.toLowerCase().replace(/\s+/g, " ").trim(); };
    document.querySelectorAll("input[data-filter]").forEach(function (input) {
      var items = document.querySelectorAll(input.getAttribute("data-filter"));
      var empty = document.querySelector(input.getAttribute("data-filter-empty") || "#none");
      input.addEventListener("input", function () {
        var phrases = input.value.split(",").map(squeeze).filter(Boolean);
        var visible = 0;
        items.forEach(function (item) {
          var text = squeeze(item.textContent);
          var shown = phrases.every(function (p) { return text.indexOf(p) >= 0; });
          item.classList.toggle("hidden-by-filter", !shown);
          if (shown) { visible += 1; }
        });
        if (empty) { empty.hidden = visible > 0; }
      });
    });
  });
})();
