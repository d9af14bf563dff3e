// What the pages share: the server's health answer (version, database, live view port).
"use strict";
export const health = {};
