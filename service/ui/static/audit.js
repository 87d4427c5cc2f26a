// FDT Navigator audit page: a little plain JavaScript; every page also works without it.
(function () {
  "use strict";
  document.documentElement.classList.add("js");

  // Filter a list (the rules) by what is typed: comma-separated phrases, all of them, each
  // matched whole: "D0 is SC" is not "D0 is not SC", and "R1" is not R10; spaces and case do
  // not count. It runs once typing pauses (a keystroke filtering 700 rules took 0.6 s).
  // data-filter-status names a live region (role=status) that says how many items match, or
  // that none does, so a screen reader announces what typing did (the "none" was only shown);
  // the list's data-filter-applied says what the filter shows now.
  var DEBOUNCE_MS = 200;
  var squeeze = function (text) { return text.toLowerCase().replace(/\s+/g, " ").trim(); };
  var wordChar = /[a-z0-9_]/;
  var matchesWhole = function (text, phrase) {
    var startsWord = wordChar.test(phrase.charAt(0));
    var endsWord = wordChar.test(phrase.charAt(phrase.length - 1));
    for (var i = text.indexOf(phrase); i >= 0; i = text.indexOf(phrase, i + 1)) {
      var before = i > 0 ? text.charAt(i - 1) : "";
      var after = text.charAt(i + phrase.length);
      if ((!startsWord || !wordChar.test(before)) && (!endsWord || !wordChar.test(after))) {
        return true;
      }
    }
    return false;
  };
  var setUpFilter = function (input) {
    var items = Array.prototype.slice.call(document.querySelectorAll(input.getAttribute("data-filter")));
    var texts = items.map(function (item) { return squeeze(item.textContent); });
    var status = document.querySelector(input.getAttribute("data-filter-status") || "#none");
    var noun = function (n) { return n === 1 ? "rule" : "rules"; };
    var list = items.length ? items[0].parentNode : null;
    var timer = null;
    var apply = function () {
      timer = null;
      var phrases = input.value.split(",").map(squeeze).filter(Boolean);
      var visible = 0;
      items.forEach(function (item, i) {
        var shown = phrases.every(function (p) { return matchesWhole(texts[i], p); });
        item.classList.toggle("hidden-by-filter", !shown);
        if (shown) { visible += 1; }
      });
      if (status) {
        var total = items.length;
        var text;
        if (!phrases.length) {
          text = "All " + total + " " + noun(total) + " shown.";
        } else if (visible === 0) {
          text = "No rule matches the filter.";
        } else {
          text = visible + " of " + total + " " + noun(total) + " " + (visible === 1 ? "matches" : "match") + " the filter.";
        }
        status.classList.toggle("empty", visible === 0);
        if (status.textContent !== text) { status.textContent = text; }
      }
      if (list) { list.setAttribute("data-filter-applied", phrases.join(", ")); }
    };
    input.addEventListener("input", function () {
      if (timer !== null) { clearTimeout(timer); }
      timer = setTimeout(apply, DEBOUNCE_MS);
    });
    input.addEventListener("keydown", function (event) {
      if (event.key === "Enter") { event.preventDefault(); if (timer !== null) { clearTimeout(timer); } apply(); }
    });
    // a link to an item the filter hides (a tree leaf's "#rule-…") clears the filter: the
    // page went nowhere, the rule out of sight. On a change of the address's hash, and on a
    // click of such a link too: a leaf whose "#rule-…" is already the hash changes nothing,
    // so no hashchange came and the rule stayed hidden.
    var idOf = function (hash) {
      var raw = hash.charAt(0) === "#" ? hash.slice(1) : hash;
      try {
        return decodeURIComponent(raw);
      } catch (e) {
        return raw;  // a malformed escape ("%E0%A4%A") threw a URIError: the text as it is
      }
    };
    var reveal = function (hash) {
      var target = hash ? document.getElementById(idOf(hash)) : null;
      if (!target || items.indexOf(target) < 0 || !target.classList.contains("hidden-by-filter")) { return; }
      if (timer !== null) { clearTimeout(timer); timer = null; }
      input.value = "";
      apply();
      target.scrollIntoView();
    };
    window.addEventListener("hashchange", function () { reveal(location.hash); });
    document.addEventListener("click", function (event) {
      // a link opened in another tab or window leaves this page's filter as it is
      if (event.button !== 0 || event.ctrlKey || event.metaKey || event.shiftKey || event.altKey) { return; }
      var link = event.target.closest ? event.target.closest('a[href^="#rule-"]') : null;
      if (link) { reveal(link.getAttribute("href")); }
    });
    // the box does nothing without this script: it is hidden until now
    var holder = input.closest("[data-needs-js]");
    if (holder) { holder.hidden = false; }
    // the live region is in the page, empty, before its first words: a region shown at the
    // moment it is filled is not reliably announced
    if (status) { status.hidden = false; }
    // Back to the page brings the box's text back (Chromium restores form fields after
    // "load", before "pageshow", firing no input event), and the list showed every rule under
    // it: filter by what the box says. Not reveal: the box's text is what the visitor left,
    // even when the address's hash names a rule it hides (reveal cleared it).
    window.addEventListener("pageshow", function () { if (input.value.trim()) { apply(); } });
  };

  // A tree wider than its box opens scrolled to its root (it opened at the far left, the root
  // out of sight), with a button to fit it to the box's width and back.
  var setUpTree = function (box) {
    var svg = box.querySelector("svg");
    var root = svg ? svg.querySelector("[data-root]") : null;
    if (!root || box.scrollWidth <= box.clientWidth + 1) { return; }
    var centre = function () {
      var b = root.getBoundingClientRect();
      var r = box.getBoundingClientRect();
      box.scrollLeft += (b.left + b.width / 2) - (r.left + r.width / 2);
    };
    centre();
    var button = document.createElement("button");
    button.type = "button";
    button.className = "tree-fit";
    button.textContent = "fit the tree to the width";
    button.setAttribute("aria-pressed", "false");
    button.addEventListener("click", function () {
      var on = box.classList.toggle("fit");
      button.setAttribute("aria-pressed", on ? "true" : "false");
      if (!on) { centre(); }
    });
    box.parentNode.insertBefore(button, box);
  };

  document.addEventListener("DOMContentLoaded", function () {
    // The knowledge-base switch goes only when asked: its button, or Enter in the list (it
    // went on every change, so one arrow key left the page: WCAG 3.2.2).
    document.querySelectorAll("select[data-submit-on-enter]").forEach(function (select) {
      select.addEventListener("keydown", function (event) {
        if (event.key === "Enter" && select.form) { event.preventDefault(); select.form.requestSubmit(); }
      });
    });
    document.querySelectorAll("input[data-filter]").forEach(setUpFilter);
    document.querySelectorAll(".tree-box").forEach(setUpTree);
  });
})();
