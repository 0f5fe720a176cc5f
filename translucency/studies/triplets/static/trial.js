// One 2AFC trial: F/ArrowLeft answers "a", J/ArrowRight answers "b" (or click); the form posts once.
// The three images stay hidden until all have decoded; stage.js then sizes and shows them
// together, and the response-time clock starts at the frame that paints them. Answers before that
// are ignored. The next trial's images are fetched meanwhile, so they come from the browser's cache.
(function () {
  "use strict";
  var form = document.getElementById("trial-form");
  if (!form) { return; }
  var rt = document.getElementById("rt");
  var submitted = false;
  var view = TranslucencyStage.start({
    form: form,
    stage: document.getElementById("stage"),
    images: Array.prototype.slice.call(form.querySelectorAll("img.stimulus")),
    tooSmall: document.getElementById("too-small"),
    loadError: document.getElementById("load-error"),
    native: form.dataset.display === "native",
  });

  (form.dataset.preload || "").split(" ").filter(Boolean).forEach(function (name) {
    var next = new Image();
    next.src = "/images/" + name;
  });

  form.addEventListener("submit", function (ev) {
    if (submitted || view.shownAt() === null) { ev.preventDefault(); return; }
    submitted = true;
    rt.value = String(Math.round(performance.now() - view.shownAt()));
  });
  function send(choice) {
    if (submitted || view.shownAt() === null) { return; }
    var button = document.getElementById("choice-" + choice);
    button.classList.add("picked");
    if (form.requestSubmit) { form.requestSubmit(button); } else { button.click(); }
  }
  document.addEventListener("keydown", function (ev) {
    var choice = TranslucencyStage.keyChoice(ev);
    if (choice) { ev.preventDefault(); send(choice); }
  });
})();
